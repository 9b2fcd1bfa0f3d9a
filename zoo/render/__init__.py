"""Rendering a sweep read back from MLflow: formatting, on the analysis wing's numbers.

    table.py       `zoo table`: the ablation table (Markdown, LaTeX, CSV, HTML) and the claims' verdicts
    report.py      `zoo report`: one self-contained HTML page with the figures
    results_md.py  `zoo results`: RESULTS.md, one section per paper sweep
"""
