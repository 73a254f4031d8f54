site_name: rigpipe
site_description: Gear test-rig measurement pipeline — ingest, derive, simulate, compare
docs_dir: docs
site_dir: build/site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

# Reference pages generated from the code (CLI, rig schema, model cards): docs/_hooks/rigpipe_docs.py
hooks:
  - docs/_hooks/rigpipe_docs.py

exclude_docs: |
  _hooks/
  img/make_*.py

validation:
  nav:
    omitted_files: warn      # a page in docs/ that the nav does not list fails the strict build
    not_found: warn          # so does a nav entry whose page does not exist
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_if_no_docstring: false
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Describe your own rig: tutorials/own-rig.md
      - Your first recording: tutorials/first-recording.md
      - Compare with a model of your gear pair: tutorials/model-card.md
      - A CAN rig: tutorials/can-rig.md
      - A run-up and a campaign: tutorials/runup-campaign.md
  - How-to guides:
      - Ingest recordings: ingest.md
      - CAN logs: can.md
      - Compare measurement and model: compare.md
      - Quick-look plots: plot.md
      - Export to other tools: export.md
      - Live CAN capture: record.md
      # Pages of this round's other helpers: uncomment each line when its page is merged. The strict
      # build (and tests/test_docs_site.py) fails while a page in docs/ is missing from the nav.
      - Long recordings: long-recordings.md
      - Streaming store: streaming-store.md
      - Derive in blocks: block-derive.md
      - Accumulating metrics: accumulating-metrics.md
      - Large CAN logs: can-logs.md
      - Run-ups: run-ups.md
      - Campaigns: campaigns.md
  - Explanation:
      - Architecture: architecture.md
      - The measurement chain: measurement-chain.md
      - Noise floor of encoder-derived TE: encoder-noise.md
      - Gear pair physics: gear-physics.md
      - Gear dynamics and the virtual rig: dynamics.md
      - Finite elements and the double helical pinion: fe-double-helical.md
      - Source papers (seed 000–004): references.md
  - Reference:
      - Command line: reference/cli.md
      - Command line conventions: cli-conventions.md
      - Rig description (rig.toml): reference/rig-schema.md
      - Model cards: reference/model-cards.md
      - Python API:
          - Ingest and store: reference/api/ingest.md
          - Rig description: reference/api/rig.md
          - Signal processing: reference/api/signal.md
          - Measurement chain (derive): reference/api/derive.md
          - Gear physics: reference/api/gears.md
          - Dynamics: reference/api/dynamics.md
          - Compare: reference/api/compare.md
          - Executors: reference/api/executor.md
