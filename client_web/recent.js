// This phone's captures, kept in localStorage so that a reload, Back or a closed tab can return to
// them: [{id, method, created (ms since 1970), seen (its end was shown here)}], newest first, at most KEEP.

const KEY = "svbrdf.jobs";
const KEEP = 12;

export function recentJobs() {
  try {
    const list = JSON.parse(localStorage.getItem(KEY) || "[]");
    return Array.isArray(list) ? list.filter((j) => j && typeof j.id === "string") : [];
  } catch {
    return [];
  }
}

function save(list) {
  try { localStorage.setItem(KEY, JSON.stringify(list.slice(0, KEEP))); } catch { /* private mode */ }
}

// Add a job at the front (a job already kept stays where it is).
export function rememberJob(job) {
  const list = recentJobs();
  if (list.some((j) => j.id === job.id)) return;
  const created = job.created_at ? Date.parse(job.created_at) : Date.now();
  save([{ id: job.id, method: job.method, created }, ...list]);
}

// The page showed the job's end (its result or its failure): the first screen no longer offers it.
export function markSeen(id) {
  const list = recentJobs();
  const job = list.find((j) => j.id === id);
  if (job && !job.seen) { job.seen = true; save(list); }
}

export function forgetJob(id) {
  save(recentJobs().filter((j) => j.id !== id));
}
