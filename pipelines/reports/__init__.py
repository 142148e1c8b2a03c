"""What a reader looks at: the accuracy report (``accuracy``) with its first-screen
``summary``, the shared ``tables``, the growth ``history``, the tolerance report."""
