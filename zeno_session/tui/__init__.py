"""The Textual operator app (SPEC §11): the only package that imports Textual.

It drives `zeno_session.session` (Session, Trial); it holds no science of its own.
"""
