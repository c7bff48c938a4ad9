"""Analysis: a solution against truth or another estimate, its figures and reports.

Above the core and ``navsvc.io`` (it reads logs); nothing in the core or ``navsvc.io`` imports
it (tests/test_layering.py holds that).
"""
