"""The two photo views and what they draw, one module an idea.

- :mod:`.viewport`: ``ZoomPanView``, zoom, fit and pan over a photo;
- :mod:`.photo_view`: ``PhotoView``, one side of the session model on screen, mouse and keys
  to the :class:`~app.model.interaction.CanvasController`;
- :mod:`.overlay`, :mod:`.mesh`, :mod:`.pairs`: the items (the warped overlay, the grid, the pairs),
  on :mod:`.model_item`'s base; :mod:`.handles`: the pairs' cached glyphs;
- :mod:`.loupe`: the magnifier shown while an endpoint moves;
- :mod:`.drawing`: pair colours, kind marks, arrays as QImages.
"""
from .drawing import PALETTE, array_to_qimage, pair_colour
from .photo_view import PhotoView

__all__ = ["PhotoView", "pair_colour", "PALETTE", "array_to_qimage"]
