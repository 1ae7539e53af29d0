"""mkdocs hook: the repository's figures/ (PNG and JSON) join the site at figures/, so the
workflow pages show the figures the experiments wrote, by the same relative paths as the README."""

import os

from mkdocs.structure.files import File

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def on_files(files, config):
    figures = os.path.join(ROOT, "figures")
    for name in sorted(os.listdir(figures)):
        if name.endswith((".png", ".json", ".csv")):
            files.append(File.generated(config, f"figures/{name}", abs_src_path=os.path.join(figures, name)))
    return files
