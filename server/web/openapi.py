"""The OpenAPI 3.0 description of the API, served at ``/api/v1/openapi.json``.

Written by hand next to the views it describes; ``tests/web`` checks every
route is in it and fuzzes the server against it (schemathesis).
"""

from __future__ import annotations

from server import __version__
from server.export import ROLES
from server.jobs import TEXTURE_MAPS, Settings

_NULLABLE_STRING = {"type": "string", "nullable": True}
_NULLABLE_NUMBER = {"type": "number", "nullable": True}
_TIME = {"type": "string", "format": "date-time", "nullable": True}

_SCHEMAS = {
    "Error": {
        "type": "object", "required": ["error"],
        "properties": {"error": {
            "type": "object", "required": ["code", "message", "status"],
            "properties": {
                "code": {"type": "string", "description": "Machine-readable reason, e.g. `too_dark`, "
                                                          "`unsupported_format`, `job_not_found`."},
                "message": {"type": "string", "description": "What is wrong and what to do, for the user."},
                "status": {"type": "integer"},
                "field": _NULLABLE_STRING,
            }}},
    },
    "Issue": {
        "type": "object", "required": ["code", "message"],
        "description": "An input-check finding (server.capture.Issue) or a service warning.",
        "properties": {"code": {"type": "string"}, "severity": {"type": "string"},
                       "message": {"type": "string"}},
    },
    "JobError": {
        "type": "object", "nullable": True, "required": ["code", "message"],
        "properties": {"code": {"type": "string"}, "message": {"type": "string"}},
    },
    "Photo": {
        "type": "object",
        "properties": {"format": {"type": "string", "enum": ["JPEG", "PNG", "HEIF"]},
                       "size": {"type": "array", "items": {"type": "integer"}, "minItems": 2, "maxItems": 2,
                                "description": "width, height in pixels"},
                       "bytes": {"type": "integer"}},
    },
    "Session": {
        "type": "object",
        "description": "An uploaded rig session, as read by the server.",
        "properties": {"bytes": {"type": "integer", "description": "size of the uploaded archive"},
                       "files": {"type": "integer", "description": "files unpacked (manifest and photos)"},
                       "unpacked_bytes": {"type": "integer"},
                       "texels": {"type": "array", "items": {"type": "integer"}, "minItems": 2, "maxItems": 2,
                                  "description": "rows, cols of the texel grid"},
                       "frequencies": {"type": "integer"}},
    },
    "Job": {
        "type": "object",
        "required": ["id", "state", "method", "stage", "progress", "warnings", "error", "links", "created_at"],
        "properties": {
            "id": {"type": "string", "pattern": "^[A-Za-z0-9_-]{24}$"},
            "state": {"type": "string", "enum": ["queued", "running", "succeeded", "failed"]},
            "method": {"type": "string", "description": "A photo method from /methods, or `fourier` for a "
                                                        "rig session."},
            "options": {"type": "object", "additionalProperties": True},
            "stage": {"type": "string", "description": "`queued`, `starting`, `checks`, the method's own "
                                                       "stages, `export`, `done` or `failed`."},
            "stage_label": {"type": "string", "description": "The stage in plain words for a person, e.g. "
                                                             "\"Matching the two photos\"."},
            "progress": {"type": "number", "minimum": 0, "maximum": 1,
                         "description": "Fraction of the whole job done; never decreases over the job's life."},
            "eta_s": {"type": "number", "minimum": 0, "nullable": True,
                      "description": "Estimated seconds left (elapsed time over progress, smoothed); null when "
                                     "unknown (queued, failed, or too early to tell), 0 once succeeded."},
            "iteration": {"type": "integer", "nullable": True,
                          "description": "The method's step count, running on across its levels."},
            "tiled": {"type": "boolean", "description": "Succeeded jobs: the maps are a tileable tile (one-shot) "
                                                        "to be repeated by a viewer; false for full maps."},
            "downloads": {"type": "array", "description": "Succeeded jobs: the downloads, the one-tap "
                                                          "`material.glb` first, then `result.zip`, then "
                                                          "`result_full.zip` when full resolution was asked for.",
                          "items": {"type": "object", "required": ["name", "label", "bytes", "url", "key", "role"],
                                    "properties": {"name": {"type": "string"}, "label": {"type": "string"},
                                                   "bytes": {"type": "integer"}, "url": {"type": "string"},
                                                   "key": {"type": "string", "description": "The file's row of "
                                                           "the table of result files (`glb`, `zip`, "
                                                           "`zip_full`)."},
                                                   "role": {"type": "string", "enum": list(ROLES)}}}},
            "files": {"type": "array", "items": {"$ref": "#/components/schemas/ResultFile"},
                      "description": "Succeeded jobs: every result file with its role, label, media type and "
                                     "URLs (as GET /jobs/{job_id}/files lists them)."},
            "detail": {"type": "object", "nullable": True, "additionalProperties": True},
            "warnings": {"type": "array", "items": {"$ref": "#/components/schemas/Issue"}},
            "timings": {"type": "object", "additionalProperties": {"type": "number"}},
            "error": {"$ref": "#/components/schemas/JobError"},
            "attempt": {"type": "integer", "minimum": 1},
            "created_at": _TIME, "updated_at": _TIME, "started_at": _TIME, "finished_at": _TIME,
            "inputs": {"type": "object", "properties": {
                "flash": {"type": "array", "items": {"$ref": "#/components/schemas/Photo"},
                          "description": "The flash photos, in the order taken."},
                "noflash": {"$ref": "#/components/schemas/Photo"},
                "geometry": {"type": "object", "description": "Known geometry given with the photos: how many "
                                                              "entries, and whether they are rectified.",
                             "properties": {"photos": {"type": "integer"}, "rectified": {"type": "boolean"}}},
                "colorspace": {"type": "string", "enum": ["srgb", "linear"]},
                "focal_35mm": _NULLABLE_NUMBER,
                "session": {"$ref": "#/components/schemas/Session"}}},
            "links": {"type": "object", "required": ["self", "events"], "properties": {
                "self": {"type": "string"}, "events": {"type": "string"}, "files": {"type": "string"},
                "zip": {"type": "string", "description": "result.zip: the maps at 2048 px on the long side"},
                "zip_full": {"type": "string", "description": "result_full.zip, when the job's options asked for "
                                                              "`full_resolution`"},
                "glb": {"type": "string", "description": "material.glb: binary glTF with the textures embedded"},
                "manifest": {"type": "string"},
                "preview_relight": {"type": "string"}, "preview_maps": {"type": "string"},
                "confidence": {"type": "string", "description": "The confidence map as a grey 8-bit PNG on "
                                                                "the textures' pixel grid (white = trusted), "
                                                                "where the method wrote one."},
                "maps": {"type": "object", "additionalProperties": {"type": "string"},
                         "description": "File stem -> URL of each map and glTF texture PNG (`diffuse`, ..., "
                                        "`metallicRoughness`)."},
                "textures": {"type": "object", "additionalProperties": {"type": "string"},
                             "description": "Map -> its small 8-bit copy for viewers."},
                "thumbnails": {"type": "object", "additionalProperties": {"type": "string"},
                               "description": "Each map as a PNG of at most THUMBNAIL_MAX_SIDE (256) px."}}},
        },
    },
    "Method": {
        "type": "object", "required": ["name", "description", "inputs", "photos", "kind", "options"],
        "properties": {"name": {"type": "string"}, "description": {"type": "string"},
                       "inputs": {"type": "string", "enum": ["photos", "session"],
                                  "description": "`photos`: POST /jobs; `session`: POST /rig-sessions."},
                       "photos": {"type": "object", "nullable": True,
                                  "description": "The photos a photo method takes (null for session methods): "
                                                 "how many `flash` parts, and whether the `noflash` guide is "
                                                 "required, optional or unused.",
                                  "required": ["flash", "guide"], "properties": {
                                      "flash": {"type": "object", "required": ["min", "max"], "properties": {
                                          "min": {"type": "integer", "minimum": 1},
                                          "max": {"type": "integer", "minimum": 1}}},
                                      "guide": {"type": "string", "enum": ["required", "optional", "unused"]}}},
                       "kind": {"type": "string", "enum": ["pixel", "tile"]},
                       "options": {"type": "object", "additionalProperties": True,
                                   "description": "JSON Schema (draft 2020-12) of the method's options: "
                                                  "`properties` gives each option's type, range, `default` "
                                                  "and `description`; other names are refused (400 "
                                                  "`bad_options`)."},
                       "unavailable": {"type": "string"}},
    },
    "CheckResult": {
        "type": "object", "required": ["ok", "errors", "warnings", "measures"],
        "properties": {
            "ok": {"type": "boolean", "description": "No errors: the photo would be accepted by POST /jobs "
                                                     "(the pair's own checks aside)."},
            "errors": {"type": "array", "items": {"$ref": "#/components/schemas/CheckIssue"}},
            "warnings": {"type": "array", "items": {"$ref": "#/components/schemas/CheckIssue"}},
            "measures": {"type": "object", "additionalProperties": True,
                         "description": "`width`, `height`, `short_side` (px), `luminance_p99` (linear), "
                                        "`blur_px` (estimated blur, px at the analysis size), `texture` "
                                        "(detail contrast; below `texture_warning` a `no_texture` warning), "
                                        "`clipped_fraction` and `highlight_contrast` (flash photos)."},
            "overlap": {"type": "object", "nullable": True, "required": ["overlap", "inliers", "ok", "message"],
                        "description": "With a `reference`: how much of the photo lands on the reference "
                                       "(server.capture.plane_overlap); null when the photo cannot be decoded. "
                                       "Not `ok` also adds a `low_overlap` warning; `ok` above is unchanged.",
                        "properties": {"overlap": {"type": "number", "minimum": 0, "maximum": 1},
                                       "inliers": {"type": "integer", "minimum": 0}, "ok": {"type": "boolean"},
                                       "message": {"type": "string"}}}},
    },
    "CheckIssue": {
        "type": "object", "required": ["code", "message"],
        "properties": {"code": {"type": "string"}, "message": {"type": "string"}, "value": _NULLABLE_NUMBER,
                       "threshold": _NULLABLE_NUMBER},
    },
    "ResultFile": {
        "type": "object", "required": ["name", "bytes", "type", "url", "key", "role", "label"],
        "description": "A file of a job's result, described by the export's table of result files "
                       "(server.export.RESULT_FILES).",
        "properties": {
            "name": {"type": "string", "description": "Path relative to the result, e.g. `diffuse.png`, "
                                                      "`master_tile/normal.png`."},
            "bytes": {"type": "integer"},
            "type": {"type": "string", "description": "Media type, e.g. `image/png`, `model/gltf-binary`."},
            "url": {"type": "string", "description": "The file (GET /jobs/{job_id}/files/{name})."},
            "key": {**_NULLABLE_STRING, "description": "The file's row of the table, e.g. `diffuse_png`, `glb`, "
                                                       "`extra_image_png`; null for a file it does not know."},
            "role": {"type": "string", "nullable": True, "enum": [*ROLES, None],
                     "description": "What the file is: `map` (one SVBRDF map), `texture` (a map re-encoded "
                                    "for the glTF), `model` (glTF), `preview`, `extra_image` (a method's "
                                    "per-pixel image, e.g. the confidence map), `extra_result` (a file of a "
                                    "sub-result folder, e.g. `master_tile/`), `manifest`, `archive`."},
            "label": {"type": "string", "description": "What the file is, in words for people."},
            "map": {**_NULLABLE_STRING, "description": "Map files: the SVBRDF map (`diffuse`, `specular`, "
                                                       "`roughness`, `normal`, `anisotropy`, "
                                                       "`anisotropy_rotation`)."},
            "extra": {**_NULLABLE_STRING, "description": "The extra image or sub-result the file belongs to."},
            "texture": {"type": "string", "description": "Map and extra-image PNGs: the small 8-bit copy for "
                                                         "viewers (GET /jobs/{job_id}/textures/{name})."},
            "thumbnail": {"type": "string", "description": "Map and extra-image PNGs: the thumbnail."},
        },
    },
    "FileList": {
        "type": "object", "required": ["id", "files"],
        "properties": {"id": {"type": "string"},
                       "files": {"type": "array", "items": {"$ref": "#/components/schemas/ResultFile"}}},
    },
}


def _error(description):
    return {"description": description,
            "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}}


def _json(description, schema):
    return {"description": description, "content": {"application/json": {"schema": schema}}}


_JOB_ID = {"name": "job_id", "in": "path", "required": True, "description": "The job id from POST /jobs.",
           "schema": {"type": "string"}}
_TOKEN_QUERY = {"name": "access_token", "in": "query", "required": False,
                "description": "The API token, for clients that cannot send headers (EventSource, <img>).",
                "schema": {"type": "string"}}
_JOB = {"$ref": "#/components/schemas/Job"}
_TEXTURE_NAME = {"name": "name", "in": "path", "required": True,
                 "description": f"A map ({', '.join(f'`{m}`' for m in TEXTURE_MAPS)}) or an extra image of the "
                                "result (`confidence`, ...): the `texture` / `thumbnail` URLs of the job's `files`.",
                 "schema": {"type": "string", "pattern": "^[A-Za-z_][A-Za-z0-9_]*$", "example": "diffuse"}}


def _paths(max_bytes, session_bytes, session_texels):
    unknown_job = _error("No job with this id (deleted, expired, or a wrong link).")
    unauthorized = _error("The API token is missing or wrong (only when the server has one).")
    not_finished = _error("The job has not succeeded (still queued or running, or failed).")
    too_many = _error("A per-client limit: `too_many_jobs` (MAX_ACTIVE_JOBS queued or running) or "
                      "`upload_quota` (UPLOAD_BYTES_HOUR sent in the last hour); see `Retry-After`.")
    too_many["headers"] = {"Retry-After": {"schema": {"type": "integer"}, "description": "Seconds to wait."}}
    no_space = _error("`insufficient_storage`: the server's disk has less free space than MIN_FREE_BYTES.")
    return {
        "/api/v1/": {"get": {
            "operationId": "index", "summary": "Version and entry points", "tags": ["service"],
            "responses": {"200": _json("The index.", {"type": "object", "required": ["version", "links"]}),
                          "401": unauthorized}}},
        "/api/v1/health": {"get": {
            "operationId": "health", "summary": "Liveness (no token needed)", "tags": ["service"],
            "security": [],
            "responses": {"200": _json("The service is up.", {
                "type": "object", "required": ["status", "backend"],
                "properties": {"status": {"type": "string", "enum": ["ok"]}, "version": {"type": "string"},
                               "backend": {"type": "string", "enum": ["sqlite", "redis"]},
                               "token_required": {"type": "boolean"}}})}}},
        "/api/v1/openapi.json": {"get": {
            "operationId": "openapi", "summary": "This document", "tags": ["service"], "security": [],
            "responses": {"200": _json("OpenAPI 3.0 document.", {"type": "object"})}}},
        "/api/v1/methods": {"get": {
            "operationId": "listMethods", "summary": "Reconstruction methods installed on this server",
            "tags": ["methods"],
            "responses": {"200": _json("The methods and the default.", {
                "type": "object", "required": ["methods", "default"],
                "properties": {"methods": {"type": "array", "items": {"$ref": "#/components/schemas/Method"}},
                               "default": _NULLABLE_STRING}}), "401": unauthorized}}},
        "/api/v1/checks": {
            "get": {
                "operationId": "getChecks", "summary": "Thresholds of the input checks",
                "tags": ["service"],
                "description": "The fields of server.capture.CheckLimits, the thresholds POST /jobs applies: "
                               "`dark_level` and `clip_level` in linear units (an 8-bit sRGB code c is saturated "
                               "when srgb_to_linear(c / 255) >= clip_level), area fractions (`clip_warning`, "
                               "`clip_error`), the estimated blur in pixels at the analysis size "
                               "(`blur_warning`, `blur_error`), pixels (`min_side_flash_only`, `min_side_pair`, "
                               "`analysis_side`).",
                "responses": {"200": _json("The thresholds.", {
                    "type": "object", "required": ["limits"],
                    "properties": {"limits": {"type": "object", "additionalProperties": {"type": "number"}}}}),
                    "401": unauthorized}},
            "post": {
                "operationId": "checkPhoto", "summary": "Check one photo as POST /jobs would, without submitting",
                "tags": ["service"],
                "description": "Runs the server's capture checks on one photo through the code path of job "
                               "submission: decoding, size, darkness, clipping and highlight (flash), blur, "
                               "EXIF flash tag. Answers 200 whatever the photo: undecodable or too-small photos "
                               "are `ok: false` with the server's code (`unsupported_format`, `corrupt_image`, "
                               "`image_too_large`, `too_small`, ...) and message. Errors block the photo; "
                               "warnings may be accepted. With a `reference` (the first shot of a multi-flash "
                               "series) it also reports how much of the photo lands on it (`overlap`).",
                "requestBody": {"required": True, "content": {"multipart/form-data": {
                    "schema": {"type": "object", "required": ["photo"], "additionalProperties": False, "properties": {
                        "photo": {"type": "string", "format": "binary"},
                        "role": {"type": "string", "enum": ["flash", "noflash"], "default": "flash"},
                        "method": {"type": "string", "description": "A photo method from /methods (its "
                                                                  "smallest photo side applies); default: "
                                                                  "/methods' `default`."},
                        "colorspace": {"type": "string", "enum": ["srgb", "linear"], "default": "srgb"},
                        "reference": {"type": "string", "format": "binary",
                                      "description": "The first shot of a multi-flash series: the answer "
                                                     "then has `overlap`."}}}}}},
                "responses": {"200": _json("What the checks found.", {"$ref": "#/components/schemas/CheckResult"}),
                              "400": _error("No photo, an unknown role, method or field, or a `reference` "
                                            "that cannot be decoded (`bad_reference`)."),
                              "401": unauthorized, "413": _error("Upload too large."),
                              "415": _error("Not multipart."), "429": too_many}}},
        "/api/v1/jobs": {"post": {
            "operationId": "createJob", "summary": "Upload a capture and start its reconstruction",
            "tags": ["jobs"],
            "description": "The photos are decoded and checked before the job is queued, so unusable "
                           "photos are refused at once with the reason (`too_dark`, `clipped_highlight`, "
                           "`blurred`, `size_mismatch`, `not_aligned`, ...). File types are found by decoding, "
                           f"not by name. The whole request may be at most {max_bytes} bytes.",
            "requestBody": {"required": True, "content": {"multipart/form-data": {
                "schema": {"type": "object", "required": ["flash"], "properties": {
                    "flash": {"type": "array", "items": {"type": "string", "format": "binary"},
                              "description": "The photos taken with the flash (JPEG, PNG or HEIC), one part each, "
                                             "in the order taken; how many the method takes: its `photos` in "
                                             "/methods."},
                    "noflash": {"type": "string", "format": "binary",
                                "description": "The same view without the flash (the guide photo, where the "
                                               "method's `photos.guide` is not `unused`)."},
                    "geometry": {"type": "string", "format": "binary",
                                 "description": "The capture.json of the flash photos (camera and flash "
                                                "positions in metres, its entries in the order of the `flash` "
                                                "parts); a file or a text field. 400 `bad_geometry` where it "
                                                "cannot be read or does not fit the photos."},
                    "method": {"type": "string", "description": "A name from /methods; default: its `default`."},
                    "options": {"type": "string", "description": "JSON object of the method's options (their "
                                                              "schema: /methods), including the export's "
                                                              "`full_resolution` (also result_full.zip) and "
                                                              "`exr` (float EXR maps), both default false."},
                    "colorspace": {"type": "string", "enum": ["srgb", "linear"], "default": "srgb"},
                    "focal_35mm": {"type": "number", "description": "35 mm-equivalent focal length, "
                                                                    "overriding EXIF."}}}}}},
            "responses": {
                "202": {"description": "Accepted; the job is queued.",
                        "headers": {"Location": {"schema": {"type": "string"}, "description": "The job's URL."}},
                        "content": {"application/json": {"schema": _JOB}}},
                "400": _error("Bad request: unknown method, missing photo, bad options, unknown field."),
                "401": unauthorized,
                "413": _error("Upload too large, or a photo with too many pixels (decompression bomb)."),
                "415": _error("Not multipart, or a photo that is not a JPEG, PNG or HEIC."),
                "422": _error("A photo that cannot be used: damaged, too small, too dark, blown out, "
                              "blurred, or a pair that does not match."),
                "429": too_many, "507": no_space,
            }}},
        "/api/v1/rig-sessions": {"post": {
            "operationId": "createRigSession", "summary": "Upload a monitor-rig session and start its solve",
            "tags": ["jobs"],
            "description": "A zip of a rig session folder (`session.json` and `photos/`, as `svbrdf rig app` "
                           "records it; `svbrdf rig upload` sends one). The archive is unpacked and the session "
                           "read before the job is queued, so an unsafe or unusable session is refused at once "
                           "with the reason: not a zip (`not_a_zip`), absolute, `..` or link members "
                           "(`unsafe_path`), no manifest (`missing_manifest`), missing photos (`missing_file`) "
                           "or frequencies (`missing_frequencies`), an unusable calibration (`calibration`), "
                           "too many saturated measurements (`saturated`). The job is an ordinary job (method "
                           "`fourier`) of /jobs/{job_id}: its events, files and result.zip. "
                           f"The request may be at most {max_bytes} bytes, the session at most {session_bytes} "
                           f"bytes unpacked and {session_texels} texels.",
            "requestBody": {"required": True, "content": {"multipart/form-data": {
                "schema": {"type": "object", "required": ["session"], "properties": {
                    "session": {"type": "string", "format": "binary",
                                "description": "The zipped session folder (stored or deflated members)."},
                    "options": {"type": "string",
                                "description": "JSON object of the `fourier` method's options (their "
                                               "schema: /methods)."}}}}}},
            "responses": {
                "202": {"description": "Accepted; the job is queued.",
                        "headers": {"Location": {"schema": {"type": "string"}, "description": "The job's URL."}},
                        "content": {"application/json": {"schema": _JOB}}},
                "400": _error("Bad request: no session file, bad options, unknown field."),
                "401": unauthorized,
                "413": _error("Upload too large, a session that unpacks past the limit (zip bomb), or a photo "
                              "or texel grid over its limit."),
                "415": _error("Not multipart, or a session that is not a zip archive."),
                "422": _error("An unsafe archive or a session that cannot be solved: no manifest, missing "
                              "photos or frequencies, unusable calibration, saturated."),
                "429": too_many, "507": no_space,
            }}},
        "/api/v1/access": {"post": {
            "operationId": "grantAccess", "summary": "Trade the token for the access cookie (browsers)",
            "tags": ["service"],
            "description": "Sets the `svbrdf_access` cookie (HttpOnly, SameSite=Strict, path /api/, Secure "
                           "over HTTPS) to the token this request presents, so that images, event streams "
                           "and download links need no token in their URLs.",
            "responses": {"204": {"description": "The cookie is set (where the server has a token)."},
                          "401": unauthorized}}},
        "/api/v1/access/qr.svg": {"get": {
            "operationId": "accessQrCode", "summary": "QR code of the access URL, for a phone to scan",
            "tags": ["service"],
            "description": "The server's address for phones (PUBLIC_URL, or this request's origin) with the "
                           "token in its fragment (`#token=...`), as an SVG QR code.",
            "responses": {"200": {"description": "The QR code.", "content": {"image/svg+xml": {"schema": {
                "type": "string"}}}}, "401": unauthorized}}},
        "/api/v1/jobs/{job_id}": {
            "parameters": [_JOB_ID, _TOKEN_QUERY],
            "get": {"operationId": "getJob", "summary": "State, stage, progress, warnings, timings, links",
                    "tags": ["jobs"],
                    "responses": {"200": _json("The job.", _JOB), "401": unauthorized, "404": unknown_job}},
            "delete": {"operationId": "deleteJob", "summary": "Delete the job and its files (stops it)",
                       "tags": ["jobs"],
                       "responses": {"204": {"description": "Deleted."}, "401": unauthorized, "404": unknown_job}}},
        "/api/v1/jobs/{job_id}/events": {
            "parameters": [_JOB_ID, _TOKEN_QUERY],
            "get": {"operationId": "jobEvents", "summary": "Server-sent events of the job's progress",
                    "tags": ["jobs"],
                    "description": "`event: job` with the Job JSON at each change until a final state; "
                                   "`event: gone` if the job is deleted; `: ping` comments to keep the stream "
                                   "open.",
                    "responses": {"200": {"description": "An event stream.",
                                          "content": {"text/event-stream": {"schema": {"type": "string"}}}},
                                  "401": unauthorized, "404": unknown_job}}},
        "/api/v1/jobs/{job_id}/files": {
            "parameters": [_JOB_ID, _TOKEN_QUERY],
            "get": {"operationId": "listFiles", "summary": "The result files", "tags": ["results"],
                    "responses": {"200": _json("The files.", {"$ref": "#/components/schemas/FileList"}),
                                  "401": unauthorized, "404": unknown_job, "409": not_finished}}},
        "/api/v1/jobs/{job_id}/files/{name}": {
            "parameters": [_JOB_ID, {"name": "name", "in": "path", "required": True,
                                     "description": "A name from the file list, e.g. `diffuse.png`, "
                                                    "`material.glb`, `result_full.zip`, `svbrdf.json`.",
                                     "schema": {"type": "string"}}, _TOKEN_QUERY],
            "get": {"operationId": "getFile", "summary": "One result file (maps, glTF, previews, manifest)",
                    "tags": ["results"],
                    "responses": {"200": {"description": "The file.", "content": {"*/*": {"schema": {
                        "type": "string", "format": "binary"}}}},
                        "401": unauthorized, "404": _error("No such job or file."), "409": not_finished}}},
        "/api/v1/jobs/{job_id}/textures/{name}": {
            "parameters": [_JOB_ID, _TEXTURE_NAME, _TOKEN_QUERY],
            "get": {"operationId": "getTexture", "summary": "A map (or the confidence map) as a small 8-bit PNG for viewers",
                    "tags": ["results"],
                    "responses": {"200": {"description": "The PNG.", "content": {"image/png": {"schema": {
                        "type": "string", "format": "binary"}}}},
                        "401": unauthorized, "404": _error("No such job or map."), "409": not_finished}}},
        "/api/v1/jobs/{job_id}/thumbnails/{name}": {
            "parameters": [_JOB_ID, _TEXTURE_NAME, _TOKEN_QUERY],
            "get": {"operationId": "getThumbnail", "summary": "A map as a thumbnail (8-bit PNG, long side 256)",
                    "tags": ["results"],
                    "responses": {"200": {"description": "The PNG.", "content": {"image/png": {"schema": {
                        "type": "string", "format": "binary"}}}},
                        "401": unauthorized, "404": _error("No such job or map."), "409": not_finished}}},
        "/api/v1/jobs/{job_id}/result.zip": {
            "parameters": [_JOB_ID, _TOKEN_QUERY],
            "get": {"operationId": "getZip", "summary": "The result files (maps at 2048 px on the long side) as "
                                                       "one zip; material.glb and result_full.zip are files of "
                                                       "their own", "tags": ["results"],
                    "responses": {"200": {"description": "The zip.", "content": {"application/zip": {"schema": {
                        "type": "string", "format": "binary"}}}},
                        "401": unauthorized, "404": unknown_job, "409": not_finished}}},
    }


def openapi_document(*, token=False, max_bytes, session_bytes=None, session_texels=None):
    """The OpenAPI 3.0.3 document.

    Parameters
    ----------
    token : bool
        The server requires an API token (adds the bearer security requirement).
    max_bytes : int
        The request size limit, stated in the uploads' descriptions.
    session_bytes, session_texels : int, optional
        The rig-session limits (unpacked bytes, texels), stated in its
        description; default the service's defaults.
    """
    session_bytes = Settings.max_session_bytes if session_bytes is None else session_bytes
    session_texels = Settings.max_session_texels if session_texels is None else session_texels
    doc = {
        "openapi": "3.0.3",
        "info": {"title": "svbrdf capture service", "version": __version__,
                 "description": "Photos of a flat material in (a flash photo, and for two-shot a no-flash "
                                "photo of the same view), SVBRDF texture maps out: diffuse, specular, "
                                "roughness, anisotropy, normals, as PNG (EXR on request), a self-contained "
                                "binary glTF and a zip. Errors are "
                                "`{\"error\": {\"code\", \"message\"}}` with a message for the user."},
        "servers": [{"url": "/"}],
        "paths": _paths(max_bytes, session_bytes, session_texels),
        "components": {"schemas": _SCHEMAS,
                       "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer"}}},
        "tags": [{"name": "service"}, {"name": "methods"}, {"name": "jobs"}, {"name": "results"}],
    }
    if token:
        doc["security"] = [{"bearer": []}]
    return doc
