"""The interactive docs load from the service itself, not from a CDN: on a network
without internet FastAPI's default /docs is a blank page."""

from __future__ import annotations

import re

import pytest
from service_helpers import ALICE, client_for


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_docs_pages_and_every_asset_they_load_come_from_the_service(make_settings, page):
    with client_for(make_settings(workers=0, tokens=f"alice:{ALICE}")) as client:  # no token sent
        answer = client.get(page)
        assert answer.status_code == 200 and answer.headers["content-type"].startswith("text/html")
        html = answer.text
        assert "/openapi.json" in html
        assets = re.findall(r"""(?:src|href)=["']([^"']+)["']""", html)
        assert assets, html
        external = [url for url in assets if re.match(r"(https?:)?//", url)]
        assert not external, external
        for url in assets:
            asset = client.get(url)
            assert asset.status_code == 200 and len(asset.content) > 1000, url
        assert client.get("/openapi.json").status_code == 200
