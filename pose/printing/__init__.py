"""fanfive.pose.printing — pages to print at true size: drawn once, written as PDF or PNG.

Takes: a :class:`~fanfive.pose.printing.drawing.Page` (filled shapes, lines and text placed in
metres on the paper). Gives: a PDF whose shapes are vector paths at their exact size
(:mod:`.pdf`), or a raster at a chosen resolution (:func:`~.drawing.rasterise`) saved as a PNG
whose ``pHYs`` chunk carries that resolution (:mod:`.png`), so a printer prints it at true size.
"""
