"""studies.peers.page: the page is not overwritten without --force."""

import pytest

from studies.peers import page


def test_existing_page_is_not_overwritten(tmp_path):
    out = tmp_path / "PEERS.md"
    out.write_text("mine")
    with pytest.raises(SystemExit) as exc:
        page.main(["--out", str(out)])
    assert exc.value.code == 2 and out.read_text() == "mine"
