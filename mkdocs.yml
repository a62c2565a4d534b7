# The documentation site: `make docs` builds it with `mkdocs build --strict` into build/site.
site_name: dough
site_description: Roll elasto-plastic dough into a log of a goal length with an elastic-band hand (Matl & Bajcsy, IROS 2021)
docs_dir: docs
site_dir: build/site
theme:
  name: readthedocs
  navigation_depth: 3

nav:
  - Home: index.md
  - Commands: commands.md
  - Configuration: configuration.md
  - Data layout: data.md
  - Viewing a session: view.md
  - Method: method.md
  - The simulator: simulator.md
  - Simulator studies: studies.md
  - Identifying the simulator: identification.md
  - Reproducing the paper: reproducibility.md
  - Architecture: architecture.md
  - The real rig: hardware.md
  - Reference:
      - CLI reference: cli.md
      - API reference: api.md

# Every page is in the nav, and every link and anchor must resolve: with --strict each of these fails the build.
validation:
  omitted_files: warn
  not_found: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code

plugins:
  - search
  - mkdocs-typer2
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            heading_level: 3
            members_order: source
            filters: ["!^_"]
