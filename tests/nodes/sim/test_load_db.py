"""sim.load_db: junk files refused with a clear error naming the file."""

from __future__ import annotations

import pytest

from hairgraph import EvalContext, NodeInputError
from hairgraph_nodes.sim.load_db import LoadDB


@pytest.mark.parametrize("content", [b"", b"not a zip", b"PK\x03\x04garbage"])
def test_junk_files_are_refused(tmp_path, content):
    (tmp_path / "bad.hgdb").write_bytes(content)
    with pytest.raises(NodeInputError, match="bad.hgdb"):
        LoadDB().compute(file="bad.hgdb", ctx=EvalContext("load", base_dir=tmp_path))
