"""One builder per section of the page (data only: a :class:`~bdft.report.blocks.Section` of
plain-dict blocks; the markup is in the templates). Page order: ``bdft.report.page``."""
