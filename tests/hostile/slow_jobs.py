"""Stand-in episodes for the Ctrl-C test of the benchmark pool (importable by its workers)."""

import time


def sleep_job(spec: dict) -> dict:
    time.sleep(spec["seconds"])
    return {"status": "ok", "key": spec["key"], "spec": spec, "metrics": {}, "wall_s": spec["seconds"]}
