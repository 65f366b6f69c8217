"""``python -m asteroid_hover.codegen``: regenerate the committed C of the native FMUs."""

from .generate import write

for path in write():
    print(path)
