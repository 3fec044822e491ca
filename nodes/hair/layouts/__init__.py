"""The built-in lock layouts (hglayout JSON), made by ``_make_layouts``; a package so installs ship them."""
