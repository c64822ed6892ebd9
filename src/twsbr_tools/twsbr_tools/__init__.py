"""twsbr_tools: record topics into rosbag2 bags, echo topics, and report on bags and runs.

Console scripts: ``twsbr-record`` (:mod:`twsbr_tools.record`), ``twsbr-echo``
(:mod:`twsbr_tools.echo`), ``twsbr-report`` (:mod:`twsbr_tools.report`).
"""
