// Small pieces every screen of the page uses.

export const $ = (id) => document.getElementById(id);

// One line of a check list: its class ("ok", "warning", "error", "pending") draws the mark before it;
// `label` (optional) starts it in bold ("Sharpness: ...").
export function checkItem(className, code, message, label = "") {
  const li = document.createElement("li");
  li.className = className;
  li.dataset.code = code;
  if (label) {
    const b = document.createElement("b");
    b.textContent = `${label}: `;
    li.append(b);
  }
  li.append(message);
  return li;
}
