"""Orbax checkpoints of one variant's run: the runner's carry, the metrics so far and a JSON meta record.
orbax renames a step's folder when it is complete (a ``kill -9`` mid-save leaves the previous step)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


class CheckpointMismatch(RuntimeError):
    """A checkpoint exists for another configuration, or exists and neither resume nor fresh was asked."""


class Checkpoints:
    """``orbax.checkpoint.CheckpointManager`` of one variant: items ``carry`` (restored with its sharding),
    ``history`` (the metrics so far; orbax reserves ``metrics``) and ``meta`` (JSON)."""

    def __init__(self, directory: Path, keep: int = 2):
        import orbax.checkpoint as ocp

        self.ocp = ocp
        self.dir = directory.absolute()  # orbax needs absolute paths
        self.mngr = ocp.CheckpointManager(
            self.dir,
            options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True),
            item_handlers={
                "carry": ocp.StandardCheckpointHandler(),
                "history": ocp.StandardCheckpointHandler(),
                "meta": ocp.JsonCheckpointHandler(),
            },
        )

    def latest(self) -> int | None:
        return self.mngr.latest_step()

    def read_meta(self, step: int) -> dict:
        out = self.mngr.restore(step, args=self.ocp.args.Composite(meta=self.ocp.args.JsonRestore()))
        return out["meta"]

    def check_resumable(self, latest: int, fingerprint: dict, schema: int, resume: bool) -> None:
        """Raise :class:`CheckpointMismatch` (closing this manager) unless the run of ``fingerprint`` may
        resume from step ``latest``: its schema and hash, and ``resume`` asked (an unreadable step is
        judged by the next good one)."""
        try:
            meta = self.read_meta(latest)
        except Exception:  # noqa: BLE001 -- unreadable newest step: judged by the next good one
            meta = {"fingerprint": fingerprint}
        saved = meta.get("fingerprint", {})
        again = "pass --fresh to delete it and start again, or use another --checkpoints folder"
        if saved.get("schema", 1) != schema:
            msg = (
                f"{self.dir} holds a checkpoint of fingerprint schema {saved.get('schema', 1)} (another "
                f"version of lapsrl_mjx; this one writes schema {schema}); {again}"
            )
        elif saved.get("hash") != fingerprint["hash"]:
            msg = (
                f"{self.dir} holds a checkpoint of a different configuration "
                f"(its hash {saved.get('hash')}, this run {fingerprint['hash']}); {again}"
            )
        elif not resume:
            msg = (
                f"{self.dir} already holds a checkpoint at episode {latest}; pass --resume to continue "
                "it, or --fresh to delete it and start again"
            )
        else:
            return
        self.close()
        raise CheckpointMismatch(msg)

    def restore(self, step: int, abstract_carry: Any) -> tuple[Any, dict, dict]:
        a = self.ocp.args
        out = self.mngr.restore(
            step,
            args=a.Composite(
                carry=a.StandardRestore(abstract_carry), history=a.StandardRestore(), meta=a.JsonRestore()
            ),
        )
        metrics = {k: np.asarray(v) for k, v in out["history"].items()}
        return out["carry"], metrics, out["meta"]

    def restore_newest_good(self, abstract_carry: Any, want_hash: str) -> tuple[int, Any, dict, dict] | None:
        """The newest step that reads back whole, or ``None``. Steps that fail (a disk filled mid-save, a copy
        cut short) are deleted, with one warning line on stderr; a readable step of another fingerprint
        hash than ``want_hash`` raises :class:`CheckpointMismatch`."""
        import shutil
        import sys

        bad: list[str] = []
        found = None
        for step in sorted(self.mngr.all_steps(), reverse=True):
            try:
                meta = self.read_meta(step)
            except Exception as err:  # noqa: BLE001 -- orbax/tensorstore raise many types for bad files
                meta, error = None, err
            if meta is not None and meta.get("fingerprint", {}).get("hash") != want_hash:
                raise CheckpointMismatch(
                    f"{self.dir / str(step)} holds a checkpoint of a different configuration"
                )
            try:
                if meta is None:
                    raise error
                found = (step, *self.restore(step, abstract_carry))
                break
            except Exception as err:  # noqa: BLE001
                reason = (str(err).strip().splitlines() or [""])[0][:120]
                bad.append(f"{self.dir / str(step)} ({type(err).__name__}: {reason})")
        if bad:
            for entry in bad:
                shutil.rmtree(entry.split(" (", 1)[0], ignore_errors=True)
            self.mngr.reload()
            then = f"resuming from {self.dir / str(found[0])}" if found else "starting from episode 0"
            print(f"lapsrl-mjx: warning: unreadable checkpoint {'; '.join(bad)}; {then}", file=sys.stderr)
        return found

    def save(self, step: int, carry: Any, metrics: dict, meta: dict) -> None:
        a = self.ocp.args
        self.mngr.save(
            step,
            args=a.Composite(
                carry=a.StandardSave(carry), history=a.StandardSave(metrics), meta=a.JsonSave(meta)
            ),
        )

    def close(self) -> None:
        self.mngr.wait_until_finished()
        self.mngr.close()
