/* New-study form: choosing a file selects the "upload" source, so one click is enough. */
"use strict";
(() => {
  const form = document.getElementById("new-study");
  if (!form) return;
  form.querySelector('input[name="protocol_file"]').addEventListener("change", () => {
    form.querySelector('input[name="source"][value="file"]').checked = true;
  });
})();
