"""The HTTP service and the `toonlit` command line."""
