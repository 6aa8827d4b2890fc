site_name: guided_rl
site_description: Guided reinforcement learning under partial observability
docs_dir: docs
site_dir: site
nav:
  - Home: index.md
  - Guidance: guidance.md
  - Methods: methods.md
  - Experiments: experiments.md
  - Results: results.md
  - Reports: report.md
  - Baselines: baselines.md
  - COPOS: copos.md
  - COPOS step by step: copos_reference.md
  - Speed: speed.md
  - LunarLander original: lunarlander_original.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: false
