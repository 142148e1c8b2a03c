"""The design explorer (``hst explore``): a page on 127.0.0.1 where a designer moves one
parameter at a time and sees every CTQ, its interval and the model that answered it,
one-at-a-time curves, a two-parameter map with the 30 psi contour, and checks a design
on the full model. ``session`` computes; ``app`` is the page (Dash)."""
