"""The paper's studies, one module each: Figures 9, 12, 14, 15 and Table 2.

Each exposes ``run(out_dir=None, quick=False, progress=False) -> dict`` returning the
study's JSON object (keys in docs/results.md) and writing figures, JSON, CSV and a side-by-side
text table into `out_dir`.
"""
STUDIES = ("fig9", "fig12", "fig14", "table2", "fig15")
#: studies run on their own, not by ``reproduce all`` (too long for its 10 minutes)
EXTRA_STUDIES = ("robustness",)
