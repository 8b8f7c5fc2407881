"""Jobs that survive in the phone page: the URL and localStorage keep them through reload, Back and reopening.

The fast test method ``fake_pair`` runs slowly on request (``steps`` and
``delay`` options added to the page's upload), so a reload lands mid-job.
"""

from .conftest import NO_CAMERA_JS, PHONE, TOWEL, open_page, with_job_options
from .test_browser_layout import in_view

SLOW = {"steps": 24, "delay": 0.25}
"""About 6 s of progress reports."""

RECORD_PROGRESS_JS = """
window.shownProgress = [];
window.announced = [];
document.addEventListener('DOMContentLoaded', () => {
  const bar = document.getElementById('job-bar');
  setInterval(() => { if (document.body.dataset.step === 'upload') window.shownProgress.push(bar.value); }, 50);
  new MutationObserver(() => window.announced.push(document.getElementById('announce').textContent))
    .observe(document.getElementById('announce'), {childList: true, characterData: true, subtree: true});
});
"""
"""Records the progress bar's values and every text the live region announces."""


def submit_from_files(page, options):
    """Take the fake_pair photos through the camera-app path (no camera) and upload them with ``options``."""
    with_job_options(page, options)
    page.goto("/")
    page.click(".choice[data-method='fake_pair']")
    page.click("#start")
    for name in ("point.jpg", "ambient.jpg"):
        page.wait_for_selector("#camera-app.primary")
        page.set_input_files("#file-input", str(TOWEL / name))
        page.wait_for_selector("#accept:not([disabled]):not([hidden])")
        page.click("#accept")
    page.wait_for_function("location.hash.startsWith('#/job/')")
    return page.evaluate("location.hash.slice(6)")


def wait_for_result(page):
    page.wait_for_function("document.body.dataset.step === 'result' && window.svbrdf.viewer"
                           " && window.svbrdf.viewer.frame > 0")


def test_reload_mid_job_resumes_and_progress_never_goes_back(page, api):
    page.add_init_script(NO_CAMERA_JS)
    page.add_init_script(RECORD_PROGRESS_JS)
    job_id = submit_from_files(page, SLOW)
    assert page.evaluate("JSON.parse(localStorage.getItem('svbrdf.jobs')).map(j => j.id)") == [job_id]
    page.wait_for_function("document.getElementById('job-bar').value >= 0.2")
    before = page.evaluate("document.getElementById('job-bar').value")
    assert api.get(f"/jobs/{job_id}").json()["state"] == "running"
    page.reload()
    page.wait_for_function("document.body.dataset.step === 'upload' && document.getElementById('job-bar').value > 0")
    assert page.evaluate("location.hash") == f"#/job/{job_id}"
    assert page.evaluate("window.svbrdf.jobId") == job_id
    assert page.evaluate("document.getElementById('job-bar').value") >= before - 0.1  # the job went on meanwhile
    text = page.inner_text("#job-stage")
    assert "%" in text and "fit" not in text.lower().split()  # plain words, not the code's stage names
    wait_for_result(page)
    shown = page.evaluate("window.shownProgress")
    assert len(shown) > 10 and all(b >= a for a, b in zip(shown, shown[1:])), shown
    assert page.errors == []


def test_live_announcements_are_throttled(page):
    page.add_init_script(NO_CAMERA_JS)
    page.add_init_script(RECORD_PROGRESS_JS)
    submit_from_files(page, {"steps": 40, "delay": 0.2})
    wait_for_result(page)
    announced = page.evaluate("window.announced")
    # about 9 s of reports, 40+ job events: a few announcements (each stage, then at most one per 8 s)
    assert 1 <= len(announced) <= 6, announced
    assert page.evaluate("document.getElementById('job-stage').getAttribute('aria-live')") is None


def test_back_and_reopening_return_to_the_job(browser, server, api, capture_pair):
    job = api.wait(api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()["id"])
    page = open_page(browser, server)
    try:
        page.goto(f"/#/job/{job['id']}")
        wait_for_result(page)
        page.click("#again")
        page.wait_for_selector(f"#recent-list a[data-job='{job['id']}']")
        assert page.evaluate("location.hash") == "#/"
        assert "Finished" in page.inner_text("#recent-list")
        page.go_back()
        wait_for_result(page)
        assert page.evaluate("location.hash") == f"#/job/{job['id']}"
    finally:
        page.close()
    # a new tab of the same phone (same localStorage): the first screen lists the capture
    page = page.context.new_page()
    try:
        page.goto("/")
        page.click(f"#recent-list a[data-job='{job['id']}']")
        wait_for_result(page)
    finally:
        page.context.close()


def test_a_deleted_job_is_dropped_with_a_word(browser, server, api, capture_pair):
    ids = [api.wait(api.post_job(capture_pair["flash"], capture_pair["noflash"], method="fake_pair").json()["id"])["id"]
           for _ in range(2)]
    page = open_page(browser, server)
    try:
        for job_id in ids:
            page.goto(f"/#/job/{job_id}")
            wait_for_result(page)
        assert api.delete(f"/jobs/{ids[0]}").status_code == 204
        page.goto("/")  # a fresh load (no fragment) of the first screen
        page.wait_for_selector(f"#recent-list a[data-job='{ids[1]}']")
        assert page.query_selector(f"#recent-list a[data-job='{ids[0]}']") is None
        assert "deleted" in page.inner_text("#recent-note")
        assert page.evaluate("JSON.parse(localStorage.getItem('svbrdf.jobs')).map(j => j.id)") == [ids[1]]
        # a link to a deleted job lands on the first screen with a word, not on an error
        assert api.delete(f"/jobs/{ids[1]}").status_code == 204
        page.goto(f"/#/job/{ids[1]}")
        page.wait_for_function("document.body.dataset.step === 'method' && location.hash === '#/'")
        assert "deleted" in page.inner_text("#recent-note")
        assert page.errors == []
    finally:
        page.context.close()


def test_cancel_asks_first_and_only_confirming_deletes_the_job(page, api):
    page.add_init_script(NO_CAMERA_JS)
    native = []
    page.on("dialog", lambda dialog: (native.append(dialog.type), dialog.dismiss()))
    job_id = submit_from_files(page, {"steps": 200, "delay": 0.1})
    page.wait_for_function("document.getElementById('job-stage').textContent.includes('%')")
    is_open = "document.getElementById('cancel-dialog').open"
    page.click("#cancel")
    assert page.evaluate(is_open) and page.evaluate("document.activeElement.id") == "cancel-keep"
    page.click("#cancel-keep")
    assert not page.evaluate(is_open)
    page.click("#cancel")
    page.keyboard.press("Escape")
    assert not page.evaluate(is_open) and page.evaluate("document.body.dataset.step") == "upload"
    assert api.get(f"/jobs/{job_id}").status_code == 200
    page.click("#cancel")
    page.click("#cancel-confirm")
    page.wait_for_function("document.body.dataset.step === 'method' && location.hash === '#/'")
    assert api.get(f"/jobs/{job_id}").status_code == 404
    assert native == []  # no window.confirm
    assert page.errors == []


def test_reopening_the_page_offers_the_running_then_the_finished_job(browser, server, api):
    context = browser.new_context(**{**PHONE, "viewport": {"width": 360, "height": 640}}, base_url=server.url,
                                  bypass_csp=True)
    try:
        page = context.new_page()
        page.add_init_script(NO_CAMERA_JS)
        job_id = submit_from_files(page, {"steps": 40, "delay": 0.25})
        page.close()                                # the tab is closed while the job runs
        page = context.new_page()
        page.goto("/")
        page.wait_for_selector("#resume:not([hidden])")
        assert page.get_attribute("#resume-link", "data-job") == job_id
        assert in_view(page, "resume-link")
        assert any(words in page.inner_text("#resume") for words in ("still running", "waiting")), page.inner_text("#resume")
        page.close()
        api.wait(job_id)                            # it ends while no tab shows it
        page = context.new_page()
        page.goto("/")
        page.wait_for_selector("#resume:not([hidden])")
        assert "is ready" in page.inner_text("#resume") and in_view(page, "resume-link")
        page.click("#resume-link")
        wait_for_result(page)
        page.click("#again")                        # once shown, it is only under Recent captures
        page.wait_for_selector(f"#recent-list a[data-job='{job_id}']")
        assert page.is_hidden("#resume")
    finally:
        context.close()
