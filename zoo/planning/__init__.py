"""Visual planning with a trained LAM (paper Sec. 4.4, App. B.9): action adapter, joint finetuning, MPPI, tasks.

    adapter.py   ActionAdapter, fit_adapter        real actions -> the frozen IDM's latents (SGD)
    finetune.py  finetune                          adapter + FDM with L_rec + L_grid
    model.py     LatentWorldModel                  the finetuned LAM as a world model, and the visual cost
    mppi.py      MPPI, MPPIConfig                  sampling-based MPC, vectorised over samples
    tasks.py     ShapesReach, ShapesPush, PushT    environments, goals, success, true-dynamics costs
    run.py       planning_metrics, main            the protocol, the Simulator baseline, `zoo plan`
"""
