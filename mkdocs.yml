# The documentation site: `mkdocs build --strict` (in `make test`) or `mkdocs serve`.
# Generated at build time by scripts/docs_site.py (nothing copied into docs/): the CLI reference
# (every command's --help), the reports under reports/ as pages and files, the catalogue of every
# report, and ARCHITECTURE.md. Offline: no external plugin, font or inventory is fetched.
site_name: aomitsuba
site_description: Precomputed ambient occlusion for animated character skins, baked with Mitsuba 3
docs_dir: docs
site_dir: site
strict: true
hooks:
  - scripts/docs_site.py
theme:
  name: material
  font: false                       # no web fonts: the site reads offline
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - toc.follow
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false     # types live in the signatures
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
validation:
  nav:
    omitted_files: ignore           # reports are pages outside the nav, linked from it
                                    # (tests/test_docs.py checks every docs/ page is in the nav)
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Your own character: tutorials/own-character.md
      - Real motion capture: tutorials/real-mocap.md
      - Into your renderer: tutorials/renderer.md
      - Reading the validation report: tutorials/validation-report.md
      - Scaling the bake out with Dask: distributed.md
  - CLI:
      - Tour: cli-tour.md
      - Reference: cli.md
  - Measured results:
      - results/index.md
      - Real motion: results/real-motion.md
      - Synthetic library: results/synthetic.md
      - Known limits: results/limits.md
      - Model defaults: model_defaults.md
      - Real-motion protocol: real_motion_protocol.md
      - Every report: results/reports.md
  - Reliability: reliability.md
  - Patents: patents.md
  - Architecture: architecture.md
  - API reference:
      - api/index.md
      - Characters: api/character.md
      - Motion: api/motion.md
      - Bake: api/bake.md
      - Models: api/model.md
      - Validation: api/validate.md
      - Export: api/export.md
      - Errors and outputs: api/errors.md
