"""The evaluation world beside the product: rendered test sequences, dataset layouts, the RBOT
protocol, metrics and reports. Import it only where needed (`import rbot` does not):

    rbot.bench.render     off-screen rendering (pyrender on OSMesa; the only OpenGL module)
    rbot.bench.sequence   RBOT-style trajectories, backgrounds, variants; write_sequence
    rbot.bench.dataset    the dataset interface and the RBOT layout
    rbot.bench.layouts    which layout a root is in, and its reader (open_dataset)
    rbot.bench.bcot       the BCOT layout;  rbot.bench.bop: the BOP layout (with depth/)
    rbot.bench.depth_sensor  a structured-light depth sensor model;  rbot.bench.rgbd: RGB-D sequences
    rbot.bench.protocol   the RBOT protocol (with or without resets) over any tracker, per sequence
    rbot.bench.parallel   where the runs execute (this process, worker processes, a Dask cluster)
    rbot.bench.evaluate   evaluate(): a dataset's sequences, run and reported
    rbot.bench.metrics    pose errors, RBOT success, ADD / ADD-S, OPT AUC
    rbot.bench.report     tables, CSV / JSON, plots

The protocol sees a tracker only through reset(frame, T) and track(frame, T).
"""
