"""Watch any running pipeline in a browser: the ``live`` sink.

:class:`LiveSink` (``write``/``close``) hands each processed frame to a :class:`LiveServer`: an aiohttp
web app on its own asyncio loop in a daemon thread (extra ``stream``: ``pip install 'robosight[stream]'``).
``GET /`` serves one self-contained page; ``GET /ws`` is a WebSocket (no compression) that sends

* a binary message: the newest frame, annotated, as JPEG;
* a text message ``{"type": "record", "seq", "index", "t", "record": {...}}`` after each JPEG (the record
  function's dict, NaN as null; ``"error"`` when annotating or the record failed);
* a text message ``{"type": "stats", ...}`` at least twice a second: the pipeline's ``fps`` and frames
  ``written``, and for this client ``sent``, ``dropped``, ``latency_ms`` (``write()`` to the JPEG handed to
  the socket; also ``latency_ms_mean``), ``capture_latency_ms`` (now minus ``frame.t`` when that is an
  epoch time, as network sources give), ``encode_ms``, ``clients``, ``uptime_s``.

Latest frame wins, per client: ``write()`` only stores a reference to the newest (frame, result); each
client's sender takes the newest item when its previous send finished, and every item it never took
counts as dropped for it. Annotating and JPEG encoding happen in the server's encoder thread, once per
sent item, and only while a client is connected. A client that stops reading holds at most one message
beyond its socket buffer, and is cut after ``send_timeout_s``; it never slows the pipeline.

Binds 127.0.0.1 by default; another address needs a ``token``, which ``GET /`` and ``/ws`` then require as
``?token=`` (403 otherwise). The token is a password, not encryption: the page is plain HTTP.
"""

# Modules: encode (the item, the encoder: no network), clients (counters), page (the HTML), server, sink.
from robosight.io.live.encode import EncodedItem, FrameEncoder, Published, basic_record, capture_age_s
from robosight.io.live.server import LiveServer
from robosight.io.live.sink import LiveSink, make_server

__all__ = [
    "EncodedItem",
    "FrameEncoder",
    "LiveServer",
    "LiveSink",
    "Published",
    "basic_record",
    "capture_age_s",
    "make_server",
]
