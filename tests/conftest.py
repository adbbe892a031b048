"""Shared test setup: the helper modules beside this file (``data_cache``, ``osc_loopback``,
``video_files`` ...) are importable from every test folder, since pytest puts this file's folder
on ``sys.path``. Tests marked ``slow`` are left out of the quick loop: ``pytest -m "not slow"``.
"""
