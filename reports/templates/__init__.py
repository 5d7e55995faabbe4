"""The report's HTML templates (Jinja2: `base.html`, `index.html`, `scene.html`,
`failed.html`) and the assets copied beside every report (`style.css`, `viewer.js`,
`sort.js`), read by `reports.html`. A package only so that they install with it.
"""
