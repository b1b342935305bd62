site_name: jaxbiped
site_description: Differentiable gait optimization for the planar 5-link biped, with its own interior-point NLP solver
docs_dir: docs
site_dir: site
strict: true
validation:
  anchors: warn

nav:
  - Home: index.md
  - Formulation: formulation.md
  - Architecture: architecture.md
  - Solver: solver.md
  - Results: results.md
  - Reproducing the paper: reproduce.md
  - Multi-start search: multistart.md
  - Reproducible results: reproducibility.md
  - Stable gaits: stable_gaits.md
  - Co-design: codesign.md
  - Distributed sweeps: distributed.md
  - Reports:
      - Full reproduction: reproduce_full/report.md
      - Quick reproduction: reproduce_quick/report.md
  - API:
      - Overview: api/index.md
      - jaxbiped.model: api/model.md
      - jaxbiped.gait: api/gait.md
      - jaxbiped.nlp: api/nlp.md
      - jaxbiped.control: api/control.md
      - jaxbiped.simulate: api/simulate.md
      - jaxbiped.stability: api/stability.md
      - jaxbiped.studies: api/studies.md
      - jaxbiped.codesign: api/codesign.md
      - jaxbiped.cache: api/cache.md
      - jaxbiped.distributed: api/distributed.md

theme:
  name: mkdocs

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
  - admonition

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
              warn_missing_types: false
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_submodules: false
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
