# The documentation site: `make docs` (tools/build_docs.py) stages the pages into runs/docs/src (README,
# docs/*.md, the tutorials as executed notebooks, generated API and file-format pages) and builds
# runs/docs/site with --strict (a warning, such as a broken link or cross-reference, fails the build).
site_name: xfuzzy
site_description: Explainable hybrid CNN + fuzzy (TSK) wall-following robot
docs_dir: runs/docs/src
site_dir: runs/docs/site
use_directory_urls: false

theme:
  name: material
  font: false  # no web fonts fetched at view time: the site works offline
  features:
    - navigation.sections
    - search.highlight

plugins:
  - search
  - mkdocs-jupyter:
      execute: false  # the notebooks come executed from tools/notebooks.py
      include_source: true
      custom_mathjax_url: "data:text/javascript,"  # no MathJax fetched (the tutorials have no maths): works offline
      include: ["tutorials/*.ipynb", "tutorials/*.py"]
      remove_tag_config:
        remove_input_tags: [setup]
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - tools/griffe_doctest.py:FenceDoctests
            docstring_style: google
            docstring_options:
              # on: an "Args:" entry naming a parameter the signature lacks (a typo, a renamed parameter, or
              # "a, b: ..." naming two at once) fails the strict build; every entry names one parameter
              warn_unknown_params: true
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            show_signature_annotations: false

markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

validation:
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn

nav:
  - Home: index.md
  - Tutorials:
      - tutorials/t1_world_and_sensors.ipynb
      - tutorials/t2_fuzzy_rules_by_hand.ipynb
      - tutorials/t3_learning_the_rules.ipynb
      - tutorials/t4_seeing_distances.ipynb
      - tutorials/t5_hybrid_and_report.ipynb
      - tutorials/t6_your_own_world.ipynb
  - Exploring live (for teachers): explore.md
  - From the paper to the code: method.md
  - "Experiments: the CNN in the loop": experiments.md
  - Architecture: architecture.md
  - File formats: formats.md
  - Benchmarks: benchmarks.md
  - API reference:
      - sim2d: api/sim2d.md
      - xfuzzy: api/xfuzzy.md
      - xfuzzy.fuzzy: api/xfuzzy.fuzzy.md
      - xfuzzy.optim: api/xfuzzy.optim.md
      - xfuzzy.vision: api/xfuzzy.vision.md
      - xfuzzy.control: api/xfuzzy.control.md
      - xfuzzy.explain: api/xfuzzy.explain.md
      - reports: api/reports.md
