/* A console page shows participant data only to a live login, also after Back.

Every page is sent with Cache-Control: no-store, yet a browser may keep the page itself, scripts
stopped, in its back-forward cache and show it again on Back, after a logout too: the runner with
participant codes and "reconnecting…" forever. A page restored from that cache is hidden at once
and asked for again; the service answers a logged-out browser with the login page.
*/
"use strict";

window.addEventListener("pageshow", (event) => {
  if (!event.persisted) return;
  document.documentElement.hidden = true;
  window.location.reload();
});
