site_name: sts_jax
site_description: Differentiable MuJoCo-MJX simulation and auto-tuning of sit-to-stand exoskeleton controllers
docs_dir: docs
site_dir: site
exclude_docs: |
  *.py
theme:
  name: readthedocs
  navigation_depth: 2
extra_css:
  - css/extra.css
nav:
  - Home: index.md
  - Results:
      - The paper, retuned, on held-out wearers: results.md
      - Beyond the paper: beyond-the-paper.md
      - A plant that can fall: contact.md
      - Designing on the contact plant: guide/contact-design.md
      - One law for the population: guide/contact-robust.md
  - User guide:
      - Running studies: guide/running.md
      - Your own data and models: guide/own-data.md
      - The plant: guide/plant.md
      - Use it as a library: guide/library.md
      - Time series: guide/time-series.md
      - Taking a controller to hardware: guide/hardware.md
      - 'Hardware: runtime, C and SIL': guide/hardware-runtime.md
      - Quickstart notebook: guide/quickstart.md
  - Engineering:
      - Performance: performance.md
      - Scale-out: scale-out.md
      - Layout: layout.md
  - Research notes:
      - Designing on the contact plant: notes/contact-design-findings.md
  - API reference:
      - sts_jax: api/top-level.md
      - plant: api/plant.md
      - reference: api/reference.md
      - controllers: api/controllers.md
      - loop: api/loop.md
      - tuning: api/tuning.md
      - studies: api/studies.md
      - report: api/report.md
      - export: api/export.md
      - config: api/config.md
      - bench: api/bench.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
hooks:
  - docs/hooks.py
markdown_extensions:
  - admonition
  - toc:
      permalink: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            allow_inspection: false  # read the source, never import it (no JAX, no MuJoCo at build time)
            docstring_style: google
            docstring_options:
              returns_multiple_items: false  # a Returns section here is one value, its text wrapped
            extensions:
              - docs/griffe_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            docstring_section_style: list
