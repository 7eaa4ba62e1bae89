# The documentation site: `make docs` (mkdocs build --strict; `pip install '.[docs]'`). The pages are docs/*.md;
# the repository's front page is README.md. Links from the pages to files outside docs/ (README.md, results/)
# are not part of the site, so mkdocs reports them at info level; tests/test_docs_links.py checks that they exist.
site_name: chronofuse-simbench
site_description: ChronoFuse (availability-time event-based detection) and a MuJoCo-driven synthetic event-data and robustness suite
docs_dir: docs
site_dir: build/site
theme:
  name: mkdocs
strict: true
use_directory_urls: false
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: info
markdown_extensions:
  - toc:
      permalink: false
  - tables
  - fenced_code
nav:
  - Home: index.md
  - Getting started:
      - Installation, tests and CI: INSTALL.md
      - Command-line tools: CLI.md
  - Simulation:
      - Simulator: SIMULATOR.md
      - Scenes: SCENES.md
      - Real datasets: DATASETS.md
  - Detection:
      - Models and training: MODELS.md
      - Evaluation: EVALUATION.md
  - Studies and tasks:
      - The 1×–4× study: STUDY.md
      - Gymnasium environments: ENVS.md
      - Interception: INTERCEPT.md
  - Reference:
      - Performance: PERFORMANCE.md
      - Architecture: ARCHITECTURE.md
      - Contracts: CONTRACTS.md
