"""lightgap's top layer: what the two renderers' frames mean side by side — image
metrics, the cause-by-cause analysis, the speed–accuracy axis, charts and the HTML
report — and the `lightgap` command line (`reports.cli`) that drives them.

It imports `scenes`, `phong` and `reference`; none of them imports it, and nothing
here imports `reports.cli`. README's Layout lists its modules.
"""
