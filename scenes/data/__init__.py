"""Data files kept with the base layer: the Utah teapot's 32 Bézier patches
(`utah_teapot.json`, read by `scenes.geometry`) and the Cornell box's published
measurements — geometry, reflectance and lamp spectra (`cornell_box.json`, read by
`tools/cornell_obj.py` and `tools/spectra_csv.py`). A package only so that they
install with it.
"""
