"""Running episode specs: in this process, in a process pool (surviving dead workers and
Ctrl-C) or on Ray; each result goes to a callback as soon as it is there."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .episode import run_spec


class _Progress:
    def __init__(self, total: int, initial: int) -> None:
        self.bar = None
        try:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, initial=initial, unit="ep", file=sys.stderr, dynamic_ncols=True
            )
        except ImportError:
            self.done, self.total = initial, total
        self.failed = 0

    def update(self, result: dict[str, Any]) -> None:
        if result["status"] != "ok":
            self.failed += 1
        if self.bar is not None:
            self.bar.set_postfix_str(f"failed={self.failed}" if self.failed else "")
            self.bar.update(1)
        else:
            self.done += 1
            print(f"\r{self.done}/{self.total} episodes", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        else:
            print(file=sys.stderr)


def execute(
    specs: list[dict[str, Any]],
    workers: int,
    backend: str,
    ray_address: str | None,
    on_result: Callable[[dict[str, Any]], None],
) -> None:
    """Run ``specs`` and hand each result to ``on_result`` as it finishes."""
    if not specs:
        return
    if backend == "ray":
        _execute_ray(specs, workers, ray_address, on_result)
    elif workers <= 1:
        for spec in specs:
            on_result(run_spec(spec))
    else:
        _execute_pool(specs, workers, on_result)


def _ignore_sigint() -> None:
    """Worker start-up: Ctrl-C is the parent's to handle (it stops the workers itself)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _execute_pool(
    specs: list[dict[str, Any]], workers: int, on_result: Callable[[dict[str, Any]], None],
    run: Callable[[dict[str, Any]], dict[str, Any]] = run_spec,
) -> None:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("forkserver" if sys.platform.startswith("linux") else "spawn")
    pending = list(specs)
    while pending:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=ctx,
                                   initializer=_ignore_sigint)
        futures: dict[Any, dict[str, Any]] = {}
        delivered: set[Any] = set()
        try:
            futures = {pool.submit(run, s): s for s in pending}
            pending = []
            broken = False
            for fut in as_completed(futures):
                spec = futures[fut]
                try:
                    result = fut.result()
                except BrokenProcessPool as err:
                    # A worker died (killed, out of memory, segfault): the episode it held is
                    # reported as failed; the others are run again in a fresh pool.
                    if not broken:
                        broken = True
                        on_result(_failed(spec, f"worker process died: {err}"))
                    else:
                        pending.append(spec)
                    continue
                delivered.add(fut)
                on_result(result)
        except BaseException:
            # Interrupted (Ctrl-C) or the parent failed: keep the episodes that have finished,
            # then stop the workers now rather than after the episodes they hold.
            processes = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            wait([f for f in futures if f not in delivered], timeout=0.5)  # results in transit
            for p in processes:
                p.terminate()
            for fut in futures:
                if fut not in delivered and fut.done() and not fut.cancelled() and fut.exception() is None:
                    on_result(fut.result())
            for p in processes:
                p.join(timeout=2.0)
            raise
        pool.shutdown(wait=True)


def _failed(spec: dict[str, Any], error: str) -> dict[str, Any]:
    return {
        "status": "failed",
        "error": error,
        "metrics": {},
        "wall_s": 0.0,
        "spec": spec,
        "key": spec["key"],
    }


def _execute_ray(
    specs: list[dict[str, Any]],
    workers: int,
    address: str | None,
    on_result: Callable[[dict[str, Any]], None],
) -> None:
    try:
        import ray
    except ImportError:
        raise RuntimeError('the Ray backend needs Ray: pip install "ray>=2.9"') from None
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "configure_logging": False,
        }
        if address:
            kwargs["address"] = address
        else:
            kwargs["num_cpus"] = max(workers, 1)
        if "." not in __package__:  # a checkout: workers import `benchmarks` from it
            root = str(Path(__file__).resolve().parent.parent)
            kwargs["runtime_env"] = {
                "env_vars": {
                    "PYTHONPATH": os.pathsep.join(
                        p for p in (root, os.environ.get("PYTHONPATH", "")) if p
                    )
                }
            }
        ray.init(**kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_spec)
        refs = {remote.remote(s): s for s in specs}
        waiting = list(refs)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            for ref in done:
                try:
                    on_result(ray.get(ref))
                except Exception as err:  # the worker itself died
                    on_result(_failed(refs[ref], f"ray worker failed: {type(err).__name__}: {err}"))
    finally:
        if started:
            ray.shutdown()
