"""tests/conftest.py's XLA flag: set only where this XLA knows it (an unknown flag aborts XLA)."""

import os

from conftest import _EMITTERS_FLAG, _xla_accepts


def test_the_probe_refuses_an_unknown_flag_and_the_emitters_flag_follows_it():
    assert _xla_accepts("--xla_dump_hlo_as_text=false")
    assert not _xla_accepts("--lapsrl_no_such_xla_flag=true")
    if os.environ.get("LAPSRL_TEST_XLA_PROBED"):  # the session probed (no XLA_FLAGS of the user's)
        assert (os.environ.get("XLA_FLAGS") == _EMITTERS_FLAG) == _xla_accepts(_EMITTERS_FLAG)
