"""The HTTP layer: app factory and lifespan (app), render routes (routes), operational routes
(ops), requests within limits (limits), answers (answers), errors, metrics, OpenAPI."""
