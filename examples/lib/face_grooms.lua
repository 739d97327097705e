-- face_grooms.lua: an example styles file (face.lua's --styles): the seed's clip-plane
-- styles with the groom keys (modifiers, volume) added, the step between the seed's
-- styles and the demo's own, which grow from the head mesh (face_scene.lua), for
--   grsh examples/face.lua --styles examples/lib/face_grooms.lua
-- Each reuses a seed style's three functions and adds what makes it look like hair.
local styles, names = ...

local function with(base, extra)
  local s = {}
  for k, v in pairs(base) do s[k] = v end
  for k, v in pairs(extra) do s[k] = v end
  return s
end

-- Long and straight, with volume, clumps, thinner tips, uneven ends, a few strays.
styles.seed_long_groomed = with(styles.seed_long, {
  volume = 0.2, lift = 0.3,
  modifiers = {
    {'clump', {count = 400, strength = 0.5, shape = 2}},
    {'noise', {amplitude = 0.03, scale = 2}},
    {'taper', {tip = 0.25}},
    {'trim', {amount = 0.12}},
    {'flyaway', {fraction = 0.02, bend = 0.8}},
    {'colour_variation', {amount = 0.15}},
  },
})

-- Long and wavy.
styles.seed_long_wavy = with(styles.seed_long, {
  volume = 0.25, lift = 0.3,
  modifiers = {
    {'clump', {count = 300, strength = 0.6, shape = 1.5}},
    {'wave', {amplitude = 0.08, frequency = 1.6, phase_jitter = 0.15}},
    {'frizz', {amplitude = 0.02}},
    {'taper', {tip = 0.25}},
    {'trim', {amount = 0.1}},
    {'colour_variation', {amount = 0.15}},
  },
})

-- Curly: the bob's cut, ringlets in clumps.
styles.seed_curly = with(styles.seed_bob, {
  volume = 0.3, lift = 0.5,
  modifiers = {
    {'clump', {count = 600, strength = 0.7, shape = 0.7}},
    {'curl', {radius = 0.07, frequency = 3.5, root = 0.15, radius_jitter = 0.3, frequency_jitter = 0.15}},
    {'frizz', {amplitude = 0.02}},
    {'taper', {tip = 0.3}},
    {'colour_variation', {amount = 0.12}},
  },
})

-- A bob and a crop with volume and texture.
styles.seed_bob_groomed = with(styles.seed_bob, {
  volume = 0.15, lift = 0.3,
  modifiers = {{'clump', {count = 500, strength = 0.4, shape = 2}}, {'taper', {tip = 0.3}},
               {'trim', {amount = 0.08}}, {'colour_variation', {amount = 0.12}}},
})
styles.seed_crop_groomed = with(styles.seed_crop, {
  modifiers = {{'frizz', {amplitude = 0.01}}, {'taper', {tip = 0.4}}, {'colour_variation', {amount = 0.1}}},
})

for _, n in ipairs({'seed_long_groomed', 'seed_long_wavy', 'seed_curly', 'seed_bob_groomed', 'seed_crop_groomed'}) do
  table.insert(names, n)
end
