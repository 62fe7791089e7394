"""Analysis of evaluation trials and trained policies (paper section V).

- :mod:`.stats`   Wilson score intervals for success rates.
- :mod:`.trials`  reading and validating ``trials.csv`` files written by ``evaluate``.
- :mod:`.tables`  Table I and the robustness tables (sections V-A, V-C to V-F).
- :mod:`.pca`     PCA, silhouette scores and linear probes of internal states (V-B, V-F, Fig. 5, Fig. 7).
- :mod:`.figures` the report's figures.
- :mod:`.report_config` the ``report`` config, its reader and its checks.
- :mod:`.states`  the internal states of each checkpoint on the PCA patterns, their tables.
- :mod:`.reading` the report's prose reading of the tables.
- :mod:`.reporting` assembly of ``reports/`` (the ``report`` stage).
"""
