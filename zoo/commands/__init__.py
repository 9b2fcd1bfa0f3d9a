"""The commands: each `zoo` subcommand's main, which parses nothing (zoo/cli.py does), calls the library and prints."""


def close_and_print(tracker, run_id: str | None, headline: str, values: dict[str, float], width: int) -> int:
    """`zoo eval` and `zoo plan` on a trained model: end the run they made (a checkpoint without a run gets one),
    then print the headline and each value."""
    if not run_id:
        tracker.finish("FINISHED")
    print(f"{headline} -> run {tracker.run_id}")
    for key in sorted(values):
        print(f"  {key:<{width}} {values[key]:.5g}")
    return 0
