"""twsbr_tools: record topics into rosbag2 bags, echo topics, and report on bags and runs.

Console scripts: ``twsbr-record`` (:mod:`twsbr_tools.record`), ``twsbr-echo``
(:mod:`twsbr_tools.echo`), ``twsbr-report`` (:mod:`twsbr_tools.report`; its page:
:mod:`~twsbr_tools.report_page`, :mod:`~twsbr_tools.report_plots`,
:mod:`~twsbr_tools.animation`, :mod:`~twsbr_tools.scenario_table`). A page in headless
Chromium: ``python -m twsbr_tools.browser`` (:mod:`twsbr_tools.browser`).
"""
