"""One evaluation for every policy: fly a suite and score it (``evaluate``), the statistics
(``stats``), the exact reference (``reference``, computed by ``exact``), reports (``report``)
and learning curves (``curves``)."""
