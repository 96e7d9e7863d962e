site_name: cncilc
site_description: Spatial iterative learning control of five-axis CNC contour errors, through G-code
docs_dir: docs
site_dir: site
theme:
  name: mkdocs
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The G-code read: gcode.md
  - Machine configuration: machine.md
  - Configuration reference: config-reference.md
  - Controllers: controllers.md
  - The reference and the contour errors: reference.md
  - Learning: learning.md
  - Identification: identification.md
  - The circular test: circle.md
  - LinuxCNC: linuxcnc.md
  - Reproducing [L] and [Z]: reproducing.md
  - Speed: speed.md
  - The Python API: api.md
  - Design: design.md
