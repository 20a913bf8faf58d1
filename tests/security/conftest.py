import pytest

from lbg_net.security.certs import init_dev_pki


@pytest.fixture(scope="session")
def pki(tmp_path_factory):
    """A development CA with the default leaves, and a second, unrelated CA."""
    root = tmp_path_factory.mktemp("pki")
    ids = init_dev_pki(root / "main")
    other = init_dev_pki(root / "other", leaves={"operator": "operator.rig1"})
    return {"dir": root / "main", "ca": root / "main" / "ca.crt", "ids": ids,
            "other_ca": root / "other" / "ca.crt", "other": other}
