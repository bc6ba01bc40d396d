"""The private viser API that app/viser_internals.py uses is still there in the pinned viser; a newer viser that
moved it fails here, naming what moved, rather than breaking the browser view's keys silently."""

import viser


def test_the_private_viser_api_the_app_uses_is_present():
    from viser import _messages

    assert hasattr(_messages, "RunJavascriptMessage"), (
        f"viser {viser.__version__}: viser._messages.RunJavascriptMessage is gone; update app/viser_internals.py"
    )
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        interface = getattr(server.scene, "_websock_interface", None)
        assert interface is not None and callable(getattr(interface, "queue_message", None)), (
            f"viser {viser.__version__}: scene._websock_interface.queue_message is gone; update app/viser_internals.py"
        )
        button = server.gui.add_button("probe")
        assert isinstance(getattr(getattr(button, "_impl", None), "uuid", None), str), (
            f"viser {viser.__version__}: GUI handles lost _impl.uuid; update app/viser_internals.py"
        )
        from app.viser_internals import run_in_every_page

        run_in_every_page(server, "void 0;")  # queues without error
    finally:
        server.stop()
