-- grsh example: hair in a gust of wind. The force field that shapes the strands is a
-- function of time, so each frame grows the hair afresh under that frame's wind: a gust
-- from the side that rises, swirls and dies away over two seconds.
--
--   grsh --frames 1-48 examples/animation/wind.lua          (wind-0001.png ... wind-0048.png)
--   grsh slurm examples/animation/wind.lua --frames 1-48 --tiles 2 --output /shared/wind
--
-- The seed's hair grows joint by joint under `force(theta, phi, fx, fy, fz, x, y, z)`
-- (the follicle and the joint's position, in the hair's object space); wind is a force
-- like gravity, here gusting along x with a little turbulence that travels through the
-- hair with time.

local here = (arg and arg[0] and arg[0]:match('(.*/)')) or './'
package.path = here .. '../lib/?.lua;' .. package.path
local face = require('face_scene')

local FPS = 24
local t = (gr.frame_number() - 1) / FPS          -- seconds since the first frame
local size = tonumber(arg and arg[1]) or 240

-- The gust: builds up over the first second, dies away over the second.
local gust = 9.0 * math.sin(math.pi * math.min(t, 2.0) / 2.0) ^ 2
local long = face.styles.long

-- The demo's long style (grown from the head mesh, resting on it, with its modifiers)
-- under its own force plus the wind.
local hair = gr.hair('hair', {
  scalp = face.HEAD, mask = long.mask, collider = 'scalp',
  centre = face.CENTRE, radii = face.RADII, density = face.DENSITY / 4, segments = 16,
  length = long.length, rigidity = 1.0, pore_angle = long.pore_angle,
  volume = long.volume, lift = long.lift, modifiers = long.modifiers,
  colour = {0.45, 0.28, 0.12}, alpha = 0.6, radius = 0.004, seed = 5,
  force = function(theta, phi, fx, fy, fz, x, y, z)
    local f = long.force(theta, phi, fx, fy, fz, x, y, z)
    -- Turbulence: a wave that moves down the hair as time passes.
    local swirl = math.sin(3.0 * y - 6.0 * t + 2.0 * fz)
    return {f[1] + gust * (1.0 + 0.3 * swirl), f[2] + 0.2 * gust * swirl, f[3] + 0.15 * gust * fx}
  end,
})
-- The head faces the camera, the wind blows across it.
local root = face.scene(hair, 0)
gr.render(root, 'wind-%04d.png', size, size, face.EYE, face.VIEW, face.UP, face.FOV,
          face.AMBIENT, face.lights())
