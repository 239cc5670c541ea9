# make docs: the documentation as a static site in site/, built offline and readable from files:
# no web fonts, and no search plugin (its file:// shim is fetched from a CDN); plain .html links
site_name: toonlit
site_description: Toon-lit rendering of glTF scenes as a service
docs_dir: docs
site_dir: site
use_directory_urls: false
theme:
  name: material
  font: false
  features:
    - content.code.copy
plugins: []
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
nav:
  - Home: index.md
  - Guides:
      - A toon look in five minutes: look.md
      - Views, turntables and sprite sheets: sprites.md
      - glTF models: gltf.md
      - Finished images: finish.md
      - The preview page: preview.md
      - The look in your engine: export.md
      - The service: service.md
      - The command line: cli.md
      - Batch, containers and Kubernetes: batch.md
      - Accuracy tiers and what they cost: accuracy-tiers.md
      - GPU figures, the kit and the script: gpu.md
  - Scene reference: reference.md
  - Accuracy table: accuracy.md
  - Developing toonlit: development.md
