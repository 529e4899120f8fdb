# The documentation site: `mkdocs build --strict` (run by `make test`) writes it to out/site;
# `mkdocs serve` shows it while editing. Pages are docs/*.md; the hook adds experiments/ (the
# committed reports the pages cite) and resolves the pages' repository-relative links to it.
site_name: hneuro
site_description: Safety-critical MPC of a hybrid neuroprosthesis (exoskeleton + FES)
docs_dir: docs
site_dir: out/site
strict: true

theme:
  name: material
  font: false          # no web fonts fetched: the site reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

extra:
  generator: false     # no "Made with" link out of the site

exclude_docs: |
  hooks/

hooks:
  - docs/hooks/repo_files.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # the package laid out as it installs (solvers/ and viz/ inside hneuro/), made by the
          # hook: setuptools' package-dir puts hneuro.solvers and hneuro.viz in top-level folders
          paths: [out/api-source]
          options:
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            docstring_style: null
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - attr_list
  - md_in_html
  - pymdownx.highlight
  - pymdownx.superfences

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guides:
      - Your own subject: subject.md
      - Another person and calibration: another-person.md
      - Campaigns: campaigns.md
      - Walking sessions: walking.md
      - Reading the figures: figures.md
      - Safety forms: safety-forms.md
      - From Python: python.md
      - The controller behind a socket: device.md
  - Reference:
      - Configuration: configuration.md
      - Python API: api.md
      - Model parameters: parameters.md
      - Speed: speed.md
  - Background:
      - How the controller is built: architecture.md
      - Design notes: design.md
      - The paper's experiment: paper.md
      - Experiments: experiments/README.md
