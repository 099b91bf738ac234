"""The README's Python example runs as written, on the spine phantom's files."""
import os
import re

import numpy as np

README = os.path.join(os.path.dirname(__file__), "..", "..", "README.md")


def test_readme_example(spine_files, tmp_path, monkeypatch):
    text = open(README, encoding="utf-8").read()
    block = re.search(r"<!-- python example -->\n```python\n(.*?)```", text, re.S)
    assert block, "README.md has no python example block"
    code = block.group(1)
    assert len(code.strip().splitlines()) == 4  # import + the three lines
    os.symlink(spine_files["image"], tmp_path / "ct.nii.gz")
    os.symlink(spine_files["labels"], tmp_path / "mask.nii.gz")
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    texture = scope["texture"]
    assert sorted(texture) == [20, 21, 22, 23, 24]
    for label, t in texture.items():
        n = len(scope["surfaces"][label]["vertices"])
        assert t["hu_external"].shape == (n,) and t["hu_external"].dtype == np.float32
        # the phantom's cortex is 1000 HU, soft tissue 40: internal reads bone, external the tissue around it
        assert np.nanmedian(t["hu_internal"]) > np.nanmedian(t["hu_external"]) + 300
