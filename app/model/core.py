"""The asapcore entry points the app uses, gathered in one place (no Qt here)."""
from __future__ import annotations

from asapcore.io import photos as photo_io
from asapcore.io import session as session_module
from asapcore.rendering import render as render_module

render = render_module.render
RenderCancelled = render_module.RenderCancelled
read_image = photo_io.read_image
write_image = photo_io.write_image
image_size = photo_io.image_size
PhotoError = photo_io.PhotoError

Session = session_module.Session
Method = session_module.Method
SessionError = session_module.SessionError
load_session = session_module.load
save_session = session_module.save
