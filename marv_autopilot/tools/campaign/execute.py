"""Running a campaign's runs on a Dask cluster, writing each result the moment it arrives.

``run_one`` is what a worker executes: the very SitlOptions and ``Sitl.run`` of ``marv sitl
--speedup 0 --until-done``, in the worker's process. The client keeps a bounded window of
futures in flight (a few per worker thread) rather than submitting thousands at once, so the
scheduler's memory stays flat and Ctrl-C has little to cancel.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from marv_autopilot.tools.campaign.design import Run, command_line, sitl_options
from marv_autopilot.tools.campaign.results import FAILED, OK, ResultsTable, row_for
from marv_autopilot.tools.campaign.spec import CampaignSpec


def _error(exc: BaseException) -> str:
    text = str(exc) or repr(exc)
    return f"{type(exc).__name__}: {text}"


def execute(options: dict) -> tuple[str, str | None, dict | None]:
    """One lockstep SITL run: (status, error, report); a raise or the wall limit makes it failed."""
    from marv_autopilot.app.sitl_runner import WALL_LIMIT_FAILURE, Sitl, SitlOptions

    try:
        sitl = Sitl(SitlOptions(**options))
    except Exception as exc:   # a bad level (parameter, model file, ...) fails this run only
        return FAILED, _error(exc), None
    try:
        report = sitl.run()
    except Exception as exc:
        return FAILED, _error(exc), sitl.report()
    finally:
        sitl.close()
    failure = report.get("failure") or ""
    if failure.startswith(WALL_LIMIT_FAILURE):
        return FAILED, failure, report
    return OK, None, report


def run_one(run: Run, options: dict, command: str) -> dict[str, str]:
    """The task a Dask worker runs: one SITL run, flattened into its results row."""
    status, error, report = execute(options)
    return row_for(run, command, status, error, report)


@dataclass
class Outcome:
    done: int = 0
    failed: int = 0
    interrupted: bool = False


def run_campaign(client: object, spec: CampaignSpec, todo: Iterable[Run], table: ResultsTable,
                 progress: object | None = None, window: int | None = None) -> Outcome:
    """Submit ``todo`` to ``client``; append every row as it completes; stop cleanly on Ctrl-C."""
    from distributed import as_completed

    threads = sum(client.nthreads().values()) or 1
    window = window or max(8, 4 * threads)
    pending = iter(todo)
    inflight: dict[str, tuple[Run, str, object]] = {}
    futures = as_completed()
    outcome = Outcome()

    def submit_next() -> None:
        run = next(pending, None)
        if run is None:
            return
        command = command_line(spec, run)
        future = client.submit(run_one, run, sitl_options(spec, run), command,
                               key=f"marv-run-{run.run_id}", pure=False, retries=0)
        inflight[future.key] = (run, command, future)
        futures.add(future)

    try:
        for _ in range(window):
            submit_next()
        for future in futures:
            run, command, _ = inflight.pop(future.key)
            try:
                row = future.result()
            except KeyboardInterrupt:
                raise
            except Exception as exc:   # the worker died or the task could not run: that run failed
                row = row_for(run, command, FAILED, _error(exc), None)
            table.append(row)
            outcome.done += 1
            outcome.failed += row["status"] == FAILED
            if progress is not None:
                progress.update(1)
                progress.set_postfix(failed=outcome.failed, refresh=False)
            submit_next()
    except KeyboardInterrupt:
        outcome.interrupted = True
        client.cancel([f for _, _, f in inflight.values()], force=True)
    return outcome
