"""Sphinx configuration of the sb3-tocla documentation site (`make docs`)."""

# `make docs` installs the package (editable) before it builds: autodoc imports it from there
from sb3_tocla.version import __version__

project = "sb3-tocla"
author = "sb3-tocla contributors"
copyright = f"2026, {author}"
# the one version of the package, in sb3_tocla/version.py
version = __version__
release = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.viewcode",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]

# MyST: ::: fences; <img> tags as Sphinx images, so that the figures under results/ are copied into
# the site; anchors on headings down to ### so that links such as
# online_loop.md#the-k-bounded-lambda-return resolve
myst_enable_extensions = ["colon_fence", "html_image"]
myst_heading_anchors = 3

# autodoc: only the members a class defines, in the order of the source, and no docstring taken from
# a base class (SB3's or torch's); type hints stay in the signature, as in SB3's docs (in the
# parameter list, a class attribute's annotation, such as OnlineActorCritic.policy, would replace
# the argument's)
autodoc_default_options = {"member-order": "bysource"}
autodoc_inherit_docstrings = False
autodoc_typehints = "signature"
autodoc_typehints_format = "short"
# defaults as written in the source (nn.ReLU, 5.309958359e-4), not their repr
autodoc_preserve_defaults = True
autoclass_content = "class"

html_theme = "sphinx_rtd_theme"
html_title = f"sb3-tocla {release}"
html_theme_options = {"navigation_depth": 3}


def _dataclass_factory_defaults(app, what, name, obj, options, signature, return_annotation):
    # a dataclass field with a default_factory shows as "= <factory>", which Sphinx cannot parse: it
    # would print the whole signature as raw text
    if signature is not None and "<factory>" in signature:
        return signature.replace("<factory>", "..."), return_annotation
    return None


def setup(app):
    app.connect("autodoc-process-signature", _dataclass_factory_defaults)
